"""Deployment across a shop's machines: topology, rendered units and configs, supervisor,
security (TLS, users, access control) and fault tolerance (see ``deploy/README.md``)."""
