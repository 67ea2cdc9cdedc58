"""Command lines from dataclasses (the cleanrl shape): every field a ``--flag``, its docstring the help."""

import argparse
import ast
import inspect
import itertools
from dataclasses import fields


def _bool(text: str) -> bool:
    if text.lower() in ("1", "true", "yes", "on"):
        return True
    if text.lower() in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"{text!r}: expected true or false")


def dataclass_parser(cls: type, description: str) -> argparse.ArgumentParser:
    """A parser with ``--field-name value`` for every field of ``cls`` (underscores become dashes), its type
    and default those of the field's default, its help the field's docstring (inherited ones too)."""
    docs: dict[str, str] = {}
    for klass in reversed([k for k in cls.__mro__ if "__dataclass_fields__" in vars(k)]):  # a subclass's win
        body = ast.parse(inspect.getsource(klass)).body[0].body
        for a, b in itertools.pairwise(body):
            if isinstance(a, ast.AnnAssign) and isinstance(b, ast.Expr) and isinstance(b.value, ast.Constant):
                docs[a.target.id] = b.value.value
    parser = argparse.ArgumentParser(
        description=description, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    defaults = cls()
    for f in fields(cls):
        default = getattr(defaults, f.name)
        parser.add_argument(
            "--" + f.name.replace("_", "-"),
            type=_bool if isinstance(default, bool) else type(default),
            default=default,
            help=f"{docs.get(f.name, '')} ({default!r})",
        )
    return parser
