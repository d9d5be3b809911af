"""The `sdm` command line."""
