"""The planners, one module each, behind the protocol in `base`."""
