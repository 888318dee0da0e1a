"""seaair reports: metrics, figures and PDF reports made from MCAP traces."""
