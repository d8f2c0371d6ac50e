"""The `pursuit` command line, launchers, harnesses joining core and plants, configs."""
