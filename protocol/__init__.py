"""commap protocol: the contract both robots share (sans-IO: no zenoh, no mcap, no files but its own data)."""
