"""The robot runtime: Zenoh sessions, network flags, the robots' serve loop, OS-level knobs."""
