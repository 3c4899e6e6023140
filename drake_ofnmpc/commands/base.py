"""What every command shares: the usage error and exit codes, the option types and the JSON it prints."""

import argparse
import json
import math

EXIT_USAGE, EXIT_RUN_FAILED, EXIT_INTERRUPTED = 2, 3, 130


class UsageError(Exception):
    pass


def to_json(data) -> str:
    """JSON with NaN/inf as null (strict JSON)."""
    from ..studies.cases import clean_json

    return json.dumps(clean_json(data), indent=2, allow_nan=False)


def nonneg_int(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: must be an integer >= 0") from None
    if v < 0 or v > 4096:
        raise argparse.ArgumentTypeError(f"{v}: must be an integer in [0, 4096]")
    return v


def finite_float(strict: bool):
    """argparse type: a finite number > 0 (strict) or >= 0."""
    bound = "> 0" if strict else ">= 0"

    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r}: must be a number {bound}"
            ) from None
        if not (math.isfinite(v) and (v > 0 if strict else v >= 0)):
            raise argparse.ArgumentTypeError(
                f"{text!r}: must be a finite number {bound}"
            )
        return v

    return parse


positive_float = finite_float(strict=True)
nonneg_float = finite_float(strict=False)
