"""seaair: placeholder during restructure."""
