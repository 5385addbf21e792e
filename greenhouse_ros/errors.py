"""Errors shared by every stage: each names the field (or file and line) and the bad value."""


class GreenhouseError(Exception):
    """Base of every error this package raises on purpose."""


class ConfigError(GreenhouseError, ValueError):
    """A configuration field holds a value outside its documented range."""


class WeatherFormatError(GreenhouseError, ValueError):
    """A weather file cannot be read: wrong columns, non-monotonic time, out-of-range values."""


class ContractError(GreenhouseError, ValueError):
    """A message or record does not follow the message contract (SPEC §7)."""


def require(condition: bool, field: str, value: object, expectation: str) -> None:
    """Raise ConfigError naming `field` and `value` unless `condition` holds."""
    if not condition:
        raise ConfigError(f'{field}={value!r}: {expectation}')
