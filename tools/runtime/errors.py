"""The runtime's errors, apart from the modules that raise them (net, credentials), so that
neither imports the other for them."""


class NetError(Exception):
    """A network setting or start-up failure; the message names the value and the fix."""


class BadEndpoint(NetError):
    """A malformed ``--listen`` / ``--connect`` value: a usage error (exit 64), not a failure."""
