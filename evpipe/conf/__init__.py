"""The Hydra config tree (a package, so Hydra finds it as `pkg://evpipe.conf`)."""
