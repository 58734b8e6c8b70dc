"""Configuration sources: presets, TOML files and ``section.key=value`` overrides.

Precedence, lowest first: preset → study defaults → ``--config`` file →
named flags → ``--set`` overrides. Every source is checked for unknown
sections and keys, every value is validated by the parameter dataclasses, and
every setting the user made must take effect (:mod:`scanvib.config.effect`).
:func:`assemble` is the one place where the layers are merged; it also
records which keys the user set, so a command can refuse those it ignores.
"""

from __future__ import annotations

import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import tomli_w

from scanvib.config.params import PRESETS, SECTIONS, Config, section_fields
from scanvib.config.validation import coerce_value
from scanvib.errors import ConfigError
from scanvib.gateway.reading import check_structure, parse_toml, read_toml

__all__ = [
    "MAX_CONFIG_BYTES",
    "Assembled",
    "apply",
    "assemble",
    "build",
    "load_config",
    "load_toml",
    "parse_override",
    "parse_value",
    "preset",
    "split_key",
    "to_toml",
]

#: Largest configuration file read, in bytes (a real one is a few kB).
MAX_CONFIG_BYTES = 1 << 20


def preset(name: str) -> Config:
    """A named preset configuration."""
    try:
        return PRESETS[name]
    except KeyError:
        allowed = ", ".join(sorted(PRESETS))
        raise ConfigError(f"unknown preset {name!r}; allowed: {allowed}") from None


def split_key(key: str) -> tuple[str, str]:
    """``"controller.beta"`` → ``("controller", "beta")``, checked against the known keys."""
    section, sep, name = key.partition(".")
    if not sep:
        raise ConfigError(f"override key {key!r} is invalid; allowed: section.key")
    _check_key(section, name)
    return section, name


def _check_key(section: str, name: str) -> None:
    if section not in SECTIONS:
        allowed = ", ".join(SECTIONS)
        raise ConfigError(f"unknown section [{section}]; allowed: {allowed}")
    known = SECTIONS[section].__dataclass_fields__  # type: ignore[attr-defined]
    if name not in known:
        allowed = ", ".join(known)
        raise ConfigError(f"unknown key {section}.{name}; allowed in [{section}]: {allowed}")


def _kind(value: object) -> str:
    """What a misplaced value is, for a message ("a list", "a str"), without its content."""
    name = type(value).__name__
    return f"an {name}" if name[:1] in "aeiou" else f"a {name}"


def apply(base: Config, values: dict[str, dict[str, Any]]) -> Config:
    """Apply nested ``{section: {key: value}}`` values on top of ``base``.

    Raises
    ------
    ConfigError
        For an unknown section or key.
    ParameterError
        For an invalid value.
    """
    for section, entries in values.items():
        if section not in SECTIONS:
            _check_key(section, "")
        if not isinstance(entries, dict):
            raise ConfigError(
                f"[{section}] must be a table of keys, got {_kind(entries)}; allowed: a table"
            )
        for name in entries:
            _check_key(section, name)
    # Build all sections before validating cross-field rules of each.
    updated = {
        section: replace(getattr(base, section), **values.get(section, {})) for section in SECTIONS
    }
    return Config(**updated)


def load_toml(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read a configuration TOML file into nested dicts (not yet validated).

    The file is read through the one way in
    (:func:`scanvib.gateway.reading.read_toml`): a regular file (a folder, FIFO,
    socket or device is refused by its type before it is opened), at most
    :data:`MAX_CONFIG_BYTES`, UTF-8 (a leading byte-order mark is accepted),
    nesting at most :data:`scanvib.gateway.reading.MAX_DEPTH` deep and integers
    of at most 20 digits; it is read once, never executed.

    Examples
    --------
    >>> try:
    ...     load_toml(".")
    ... except ConfigError as exc:
    ...     print(exc)
    config file '.' is a folder; allowed: a TOML file
    """
    return read_toml(path, what=f"config file {str(path)!r}", max_bytes=MAX_CONFIG_BYTES)


def parse_value(text: str) -> Any:
    """Parse an override value as one TOML value, or take it as a bare string.

    The value is held to the limits of a TOML file (nesting at most
    :data:`scanvib.gateway.reading.MAX_DEPTH` deep, integers of at most 20
    digits), so ``[[[...]]]`` 3000 deep or a 5000-digit integer is one refusal.

    Raises
    ------
    ConfigError
        If ``text`` holds a line break or another control character (it could
        smuggle more keys into the TOML line), nests too deep or holds too
        long an integer.

    Examples
    --------
    >>> parse_value("[1, 2]"), parse_value("fast")
    ([1, 2], 'fast')
    >>> try:
    ...     parse_value("[" * 3000 + "]" * 3000)
    ... except ConfigError as exc:
    ...     print(exc)
    override value nests values more than 32 deep; allowed: at most 32 levels
    """
    bad = next((ch for ch in text if (ord(ch) < 0x20 and ch != "\t") or ord(ch) == 0x7F), None)
    if bad is not None:
        raise ConfigError(
            f"override value {text!r} holds the control character {bad!r}; "
            "allowed: one TOML value on one line"
        )
    line = f"v = {text}"
    try:
        parsed = tomllib.loads(line)
    except tomllib.TOMLDecodeError:
        return text
    except (RecursionError, ValueError):  # too deep, or an integer beyond Python's limit
        parse_toml(line, what="override value")  # raises the one way in's refusal
        raise  # pragma: no cover - parse_toml refused it above
    check_structure(parsed, what="override value")
    if set(parsed) != {"v"}:  # pragma: no cover - impossible without a line break
        raise ConfigError(f"override value {text!r} is not one value; allowed: one TOML value")
    return parsed["v"]


def parse_override(item: str) -> tuple[str, str, Any]:
    """Split ``section.key=value`` into its parts (value parsed as TOML)."""
    key, sep, text = item.partition("=")
    if not sep:
        raise ConfigError(f"override {item!r} is invalid; allowed: section.key=value")
    section, name = split_key(key.strip())
    try:
        return section, name, parse_value(text.strip())
    except ConfigError as exc:
        raise ConfigError(f"{section}.{name}: {exc}") from None


@dataclass(frozen=True)
class Assembled:
    """A configuration and the keys the user set.

    Attributes
    ----------
    config : Config
        The validated configuration.
    explicit : frozenset of str
        ``section.key`` given by a flag or override, or by the file with a
        value other than the one below it (preset and defaults).
    """

    config: Config
    explicit: frozenset[str]


def _merge(values: dict[str, dict[str, Any]], new: Mapping[str, Any]) -> None:
    for section, entries in new.items():
        if not isinstance(entries, Mapping):
            raise ConfigError(
                f"[{section}] must be a table of keys, got {_kind(entries)}; allowed: a table"
            )
        values.setdefault(section, {}).update(entries)


def _differs(base: Config, section: str, name: str, value: Any) -> bool:
    """Whether a file value changes the base (an unusable value counts as a change)."""
    meta = section_fields(section).get(name)
    if meta is None:
        return True
    try:
        coerced = coerce_value(section, name, meta, value)
    except ValueError:
        return True
    return bool(coerced != getattr(getattr(base, section), name))


def assemble(
    preset_name: str = "paper",
    config_file: str | Path | None = None,
    flags: Mapping[str, Mapping[str, Any]] | None = None,
    overrides: Iterable[str] | None = None,
    defaults: Mapping[str, Mapping[str, Any]] | None = None,
) -> Assembled:
    """Merge every source, in precedence order, and note what the user set.

    Parameters
    ----------
    preset_name : str
        Name of the preset at the bottom (:data:`scanvib.config.params.PRESETS`).
    config_file : path, optional
        A TOML file with ``[section]`` tables.
    flags : mapping, optional
        ``{section: {key: value}}`` from named flags.
    overrides : iterable of str, optional
        ``section.key=value`` items.
    defaults : mapping, optional
        A command's own defaults, between the preset and the file.

    Examples
    --------
    >>> a = assemble("paper", overrides=["controller.beta=10"])
    >>> a.config.controller.beta, sorted(a.explicit)
    (10.0, ['controller.beta'])
    """
    values: dict[str, dict[str, Any]] = {}
    _merge(values, defaults or {})
    base = apply(preset(preset_name), values)
    explicit: set[str] = set()
    if config_file is not None:
        data = load_toml(config_file)
        _merge(values, data)
        for section, entries in data.items():
            for name, value in entries.items():
                _check_key(section, name)
                if _differs(base, section, name, value):
                    explicit.add(f"{section}.{name}")
    _merge(values, flags or {})
    explicit.update(f"{s}.{k}" for s, entries in (flags or {}).items() for k in entries)
    for item in overrides or []:
        section, name, value = parse_override(item)
        _merge(values, {section: {name: value}})
        explicit.add(f"{section}.{name}")
    return Assembled(apply(preset(preset_name), values), frozenset(explicit))


def build(
    preset_name: str = "paper",
    config_file: str | Path | None = None,
    flags: Mapping[str, Mapping[str, Any]] | None = None,
    overrides: Iterable[str] | None = None,
    defaults: Mapping[str, Mapping[str, Any]] | None = None,
) -> Config:
    """Assemble a configuration from all sources and refuse settings that take no effect.

    The layers, lowest first: the preset, a study's ``defaults``, the config
    file, ``flags`` (section → key → value) and ``overrides``
    (``"section.key=value"`` strings); see :func:`assemble`.

    Raises
    ------
    ConfigError
        For an unknown preset, section or key, or an unusable file.
    ParameterError
        For an invalid value, or a setting that cannot take effect
        (:func:`scanvib.config.effect.check_settings`).
    """
    from scanvib.config.effect import check_settings

    built = assemble(preset_name, config_file, flags, overrides, defaults)
    check_settings(built.config, built.explicit)
    return built.config


def _nested(
    overrides: Mapping[str, Any] | Iterable[str],
) -> tuple[dict[str, dict[str, Any]], list[str]]:
    """Python overrides → (nested ``{section: {key: value}}``, ``"section.key=value"`` items)."""
    if isinstance(overrides, str):
        raise ConfigError(
            f"overrides = {overrides!r} is invalid; allowed: a mapping of section.key to values "
            "or a sequence of 'section.key=value' items"
        )
    nested: dict[str, dict[str, Any]] = {}
    items: list[str] = []
    if not isinstance(overrides, Mapping):
        for item in overrides:
            if not isinstance(item, str):
                raise ConfigError(
                    f"overrides item {item!r} is invalid; allowed: 'section.key=value' text"
                )
            items.append(item)
        return nested, items
    for key, value in overrides.items():
        if not isinstance(key, str):
            raise ConfigError(f"overrides key {key!r} is invalid; allowed: section.key")
        if "." not in key and isinstance(value, Mapping):  # {"controller": {"beta": 10}}
            for name, entry in value.items():
                section, name = split_key(f"{key}.{name}")
                nested.setdefault(section, {})[name] = _bounded(f"{section}.{name}", entry)
        else:
            section, name = split_key(key)
            nested.setdefault(section, {})[name] = _bounded(key, value)
    return nested, items


def _bounded(key: str, value: Any) -> Any:
    """``value`` held to the limits of a TOML file (nesting depth, integer length)."""
    return check_structure(value, what=f"overrides {key!r}")


def load_config(
    path: str | Path | None = None,
    *,
    preset: str = "paper",
    overrides: Mapping[str, Any] | Iterable[str] = (),
) -> Config:
    """A validated configuration: a preset, then a TOML file, then overrides.

    The library form of the command line's ``--preset``, ``--config`` and
    ``--set``, built on :func:`build`: every source is checked for unknown
    sections and keys, every value by its field, and a setting that would
    take no effect is refused (:func:`scanvib.config.effect.check_settings`).

    Parameters
    ----------
    path : str or pathlib.Path, optional
        A TOML file of ``[section]`` tables (as ``scanvib config`` prints).
    preset : str
        Name of the base configuration (:data:`scanvib.config.params.PRESETS`).
    overrides : mapping or sequence of str
        Values on top of the file: ``{"controller.beta": 120.0}``, nested
        ``{"controller": {"beta": 120.0}}``, or ``"section.key=value"`` items.
        Each is in the units of its field (``docs/model.md``).

    Returns
    -------
    Config

    Raises
    ------
    ConfigError
        For an unknown preset, section or key, or an unusable file.
    ParameterError
        For an invalid value (the error names the field, e.g.
        ``controller.beta``), or a setting that takes no effect.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "design.toml"
    >>> _ = path.write_text("[controller]\\nbeta = 120.0\\n")
    >>> load_config(path).controller.beta
    120.0
    >>> load_config(path, overrides={"controller.alpha": 30}).controller.alpha
    30.0
    >>> load_config(overrides={"controller.beta": -1.0})
    Traceback (most recent call last):
    ...
    scanvib.errors.ParameterError: controller.beta = -1.0 is out of range; allowed: a finite ... > 0
    """
    nested, items = _nested(overrides)
    return build(preset, path, flags=nested, overrides=items)


def to_toml(config: Config) -> str:
    """The configuration as TOML: every key that takes effect.

    Keys that take no effect in ``config`` (:func:`scanvib.config.effect.inert_keys`)
    follow their section as comments that name the switch they need, so the
    text loads back to the same configuration and hides nothing.
    """
    from scanvib.config.effect import effective_dict, inert_keys

    inert = inert_keys(config)
    full = config.to_dict()
    effective = effective_dict(config)
    parts = []
    for section in full:
        # A section none of whose keys counts is shown as a comment block.
        text = tomli_w.dumps({section: effective[section]}) if section in effective else (
            f"# [{section}]\n"
        )  # fmt: skip
        notes = [
            f"# {line}  (no effect without {inert[f'{section}.{k}']})"
            for k, v in full[section].items()
            if f"{section}.{k}" in inert
            for line in tomli_w.dumps({k: v}).splitlines()
        ]
        parts.append(text + "".join(n + "\n" for n in notes))
    return "\n".join(parts)
