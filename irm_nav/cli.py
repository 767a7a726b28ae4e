"""The one command-line dialect of every tool: `KEY=VALUE` words and a few `--flags`.

- `UPPER=value` is one of the command's options (`ENV=static_maze`, `OUT=runs`); some stand
  for a config field (`STEPS=` for `total_env_steps`).
- `lower.dotted=value` sets a config field by its name, into groups with dots
  (`agent.batch_size=256`, `env.reward_mode=sparse`); `--help` lists every field with
  its type, default and meaning.
- `--flag` switches; a flag may take the next word as its value (`--ray ADDRESS`).

Bad input stops before anything compiles with one line on stderr naming what is wrong and
the valid choices, and exit code 2 (`run`). `make train ENV=static_maze` passes its
variables as these words.
"""

from __future__ import annotations

import sys
from typing import Callable, NamedTuple

from irm_nav.typed_config import ConfigError, describe

EXIT_BAD_INPUT = 2


class Option(NamedTuple):
    help: str | Callable[[], str]  # a callable for text read from a registry when --help asks
    field: str | None = None  # the config field the option sets, if it stands for one


class Command(NamedTuple):
    usage: str  # one line: how the command is called
    doc: str  # what it does (the entry point's docstring)
    options: dict[str, Option] = {}
    flags: dict[str, str] = {}  # --flag: what it does
    value_flags: tuple[str, ...] = ()  # flags that take the next word as their value, if it is not KEY=VALUE or a flag
    fields: object | None = None  # a config whose fields can be set by name, for --help
    fields_note: str = ""  # a line before the fields in --help
    more_help: Callable[[], str] | None = None  # text after the fields (read when --help asks)


class Parsed(NamedTuple):
    options: dict[str, str]  # the UPPER options given (those that stand for a field are in `fields`)
    fields: dict[str, str]  # dotted field name -> value, as given
    flags: dict[str, str | None]  # flags given -> their value (None without one)


def parse(command: Command, argv: list[str]) -> Parsed:
    options, fields, flags = {}, {}, {}
    words = list(argv)
    while words:
        word = words.pop(0)
        if word.startswith("--"):
            if word not in command.flags:
                raise ConfigError(f"unknown flag {word}; valid flags: {', '.join(command.flags) or 'none'}")
            value = None
            if word in command.value_flags and words and "=" not in words[0] and not words[0].startswith("--"):
                value = words.pop(0)
            flags[word] = value
            continue
        key, sep, value = word.partition("=")
        if not sep or not key:
            raise ConfigError(f"expected KEY=VALUE, got {word!r}")
        if key.isupper():
            if key not in command.options:
                raise ConfigError(f"unknown option {key}; valid options: {', '.join(command.options)}"
                                  + (", or fields by name (--help lists them)" if command.fields is not None else ""))
            target = command.options[key].field
            if target:
                fields[target] = value
            else:
                options[key] = value
        elif command.fields is None:
            raise ConfigError(f"unknown option {key!r}; valid options: {', '.join(command.options)}")
        else:
            fields[key] = value
    return Parsed(options, fields, flags)


def help_text(command: Command) -> str:
    lines = [f"usage: {command.usage}", "", command.doc.strip(), ""]
    if command.options:
        lines.append("options:")
        width = max(map(len, command.options)) + 2
        lines += [f"  {name + '=':<{width}} {option.help() if callable(option.help) else option.help}" for name, option in command.options.items()]
    if command.flags:
        lines.append("flags:")
        lines += [f"  {name:<12} {text}" for name, text in command.flags.items()]
    if command.fields is not None:
        lines += ["", command.fields_note or "fields (by name, groups with dots):", describe(command.fields)]
    if command.more_help is not None:
        lines += ["", command.more_help()]
    return "\n".join(lines)


def run(command: Command, argv: list[str], main: Callable[[Parsed], object], errors: tuple[type, ...] = ()) -> object:
    """--help prints the help; otherwise `main(parse(argv))`, with bad input (ConfigError,
    FileNotFoundError and `errors`) as one line on stderr and exit code 2."""
    if "--help" in argv or "-h" in argv:
        print(help_text(command))
        return None
    try:
        return main(parse(command, argv))
    except (ConfigError, FileNotFoundError, *errors) as error:
        print(f"error: {str(error).splitlines()[0] if str(error) else type(error).__name__}", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT) from None
