"""seaair orchestrator: scenarios and SSP systems, the fmpy master algorithm, environments, traces."""
