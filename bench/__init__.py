"""`make bench`: measurements that print figures (never part of `make test`)."""
