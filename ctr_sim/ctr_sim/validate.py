"""Input checks shared by every file format and API of ctr: errors name the field and the range."""
import math


class InputError(ValueError):
    """Bad user input: the message names the field and the expected range."""


def number(value, field, low=-math.inf, high=math.inf, *, low_open=False, unit=""):
    """``value`` as a finite float in [low, high] (or (low, high] with ``low_open``).

    Accepts what YAML gives for numbers people write: PyYAML (YAML 1.1) returns ``71.0e9`` or
    ``1e-4`` as strings. Booleans and None are refused.
    """
    if isinstance(value, bool) or value is None:
        raise InputError(f"{field}: expected a number, got {value!r}")
    try:
        result = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{field}: expected a number, got {value!r}") from None
    below = result <= low if low_open else result < low
    if not math.isfinite(result) or below or result > high:
        bracket = "(" if low_open else "["
        unit = f" {unit}" if unit else ""
        if math.isinf(low) and math.isinf(high):
            expected = "a finite number"
        elif math.isinf(high):
            expected = f"a number {'>' if low_open else '>='} {low:g}{unit}"
        else:
            expected = f"a number in {bracket}{low:g}, {high:g}]{unit}"
        raise InputError(f"{field}: expected {expected}, got {value!r}")
    return result


def choice(value, field: str, choices):
    """``value`` if it is one of ``choices``; else an InputError naming ``field`` and them."""
    if value not in choices:
        raise InputError(f"{field}: expected one of {' | '.join(map(str, choices))}, "
                         f"got {value!r}")
    return value


def shipped_names(directory) -> list:
    """Names (file stems) of the YAML files shipped in ``directory``."""
    from pathlib import Path

    return sorted(path.stem for path in Path(directory).glob("*.yaml"))


def shipped_or_path(name_or_path, directory, field: str, kind: str):
    """The file ``name_or_path``, else the shipped ``directory/<name>.yaml``, as a Path.

    InputError naming ``field`` for a directory, or for neither a file nor a shipped ``kind``
    (with the shipped names).
    """
    from pathlib import Path

    path = Path(name_or_path)
    shipped = Path(directory) / f"{name_or_path}.yaml"
    if not path.exists() and shipped.is_file():
        return shipped
    if path.is_dir():
        raise InputError(f"{field}: {str(path)!r} is a directory, expected a YAML file")
    if not path.exists():
        raise InputError(f"{field}: no file {str(name_or_path)!r} and no shipped {kind} of that "
                         f"name (shipped: {', '.join(shipped_names(directory))})")
    return path


def read_yaml(path, build):
    """Load the YAML file at ``path`` and return ``build(data)``; errors start with the path.

    A directory, a missing file, bytes that are not UTF-8 text and text that is not YAML are
    refused with one line naming the file (``InputError``).
    """
    import yaml

    try:
        with open(path, encoding="utf-8") as stream:
            data = yaml.safe_load(stream)
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, expected a YAML file") from None
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except UnicodeDecodeError as err:
        raise InputError(f"{path}: not a YAML text file (byte {err.start} is not UTF-8)") \
            from None
    except yaml.YAMLError as err:
        reason = " ".join(str(err).split())
        raise InputError(f"{path}: not valid YAML ({reason})") from None
    try:
        return build(data)
    except InputError as err:
        raise InputError(f"{path}: {err}") from None
