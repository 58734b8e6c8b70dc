"""The equivalent mutants of the rooms outside the core (issue 23), for bench/mutation.py.

Each entry names a mutant (mutmut 3 names, as ``mutmut results`` lists them) and
why it cannot change what the code does. The numbers are those of the run the
reports in ``bench/results/mutation-ROOM.md`` describe: a later edit of a module
renumbers its mutants, so check an entry with ``mutmut show NAME`` before reusing it.
"""

from __future__ import annotations

__all__ = ["IMPORT_TIME", "ROOM_EQUIVALENT"]

#: Mutant name -> why it is equivalent.
ROOM_EQUIVALENT: dict[str, str] = {}

# Room config (issue 23), ``make mutation ROOM=config``.
_CE = "scanvib.config.effect.x_"
_CP = "scanvib.config.params.x_"
_CR = "scanvib.config.runs.xǁRunTableǁ"
_CS = "scanvib.config.sources.x_"
_CL = "scanvib.config.sensor_limits.x_"
_CV = "scanvib.config.validation.x_"
_STRICT = "zip(strict=...) over tuples of one length: no difference"
_CACHE = "a cache of built sections, which only saves time: the rows are equal either way"
_TAIL = "the sum reaches further into the normal tails, beyond 8σ: terms below 1e-28 change nothing"
_FRACS = (
    "another grid of offsets that still holds 0 (mod 1): Σ P_k² is largest with the "
    "acceleration centred in a bin, so the maximum is the same"
)
ROOM_EQUIVALENT.update(
    {
        _CE + "_stuck_can_work__mutmut_6": "max(2, stuck) for max(1, stuck): stuck_threshold is "
        "> 0 for every stuck >= 1 or for none (its zero cases do not depend on stuck)",
        _CP + "section_fields__mutmut_8": "every field of every section has a default "
        "(each section builds with no arguments), so f.default is never MISSING",
        "scanvib.config.runs.xǁProductColumnǁ__getitem____mutmut_7": "np.arange of Python ints "
        "is int64 without dtype=np.int64",
        "scanvib.config.runs.xǁProductColumnǁ__getitem____mutmut_11": "np.arange of Python ints "
        "is int64 without dtype=np.int64",
        _CR + "rows__mutmut_3": "stop stays None: values[start:None] is values[start:len]",
        _CR + "configs__mutmut_8": "the columns are taken to the end, but only stop - start rows "
        "are built",
        _CR + "configs__mutmut_10": "the columns are taken to the end, but only stop - start rows "
        "are built",
        **{_CR + f"configs__mutmut_{k}": _CACHE for k in (25, 26, 52, 53, 54)},
        **{_CR + f"configs__mutmut_{k}": _STRICT for k in (31, 34, 35)},
        _CR + "configs__mutmut_58": "replace(base) with no changes is a Config equal to base",
        _CS + "_kind__mutmut_7": "no type name starts with X: the vowel test is the same",
        _CS + "apply__mutmut_3": "the section is unknown, which _check_key refuses before the name",
        _CS + "apply__mutmut_6": "the section is unknown, which _check_key refuses before the name",
        _CS + "load_toml__mutmut_6": "read_toml's default max_bytes is MAX_TOML_BYTES = 1 MiB = "
        "MAX_CONFIG_BYTES",
        _CS
        + "parse_value__mutmut_39": "unreachable (pragma: no cover): one line of TOML without a "
        "line break holds one key",
        _CS + "_differs__mutmut_5": "unreachable: assemble checks the key (_check_key) first",
        _CS + "_differs__mutmut_7": "the message of the swallowed error is never shown",
        _CS + "_differs__mutmut_8": "the message of the swallowed error is never shown",
        _CS + "_differs__mutmut_15": "an unusable file value counted as not set: assemble then "
        "refuses it anyway when it applies the values",
        _CL + "stuck_threshold__mutmut_18": "threshold starts at 1: every candidate is "
        "max(stuck >= 1, k_min >= 1) · hold >= 1, so the max is the same",
        **{_CL + f"stuck_threshold__mutmut_{k}": _STRICT for k in (22, 26, 27)},
        _CL + "stuck_threshold__mutmut_37": "p >= 0.5 for p > 0.5: differs only at p = 0.5 "
        "exactly, a sum of erf differences that no sensor setting hits",
        _CL + "repeat_probability__mutmut_4": "lsb < 0 for lsb <= 0: at lsb = 0 the next branch "
        "(sigma > 20·0) returns 0/(2σ√π) = 0.0, the same",
        **{_CL + f"repeat_probability__mutmut_{k}": _TAIL for k in (20, 21, 30, 31)},
        _CL + "repeat_probability__mutmut_25": "np.arange of ints, then k + 0.5 is float anyway",
        _CL + "repeat_probability__mutmut_28": "np.arange of ints, then k + 0.5 is float anyway",
        **{_CL + f"repeat_probability__mutmut_{k}": _FRACS for k in (43, 44, 45, 46, 47, 48)},
        _CL + "repeat_probability__mutmut_62": "the bins narrowed by 2·frac: equal at frac = 0, "
        "smaller elsewhere, and the maximum is at frac = 0 (a centred bin)",
        _CL
        + "repeat_probability__mutmut_78": "Σ P_k² <= max P_k · Σ P_k <= 1: min(2, .) = min(1, .)",
        _CV + "coerce_value__mutmut_123": "value is infinite here: +inf > 0, > 1 and >= 0 alike",
        _CV + "coerce_value__mutmut_124": "value is infinite here: +inf > 0, > 1 and >= 0 alike",
    }
)

# Room gateway (issue 23), ``make mutation ROOM=gateway``.
_GR = "scanvib.gateway.reading.x_"
_CLOEXEC = (
    "O_CLOEXEC dropped or misspelt: Python opens every descriptor non-inheritable "
    "(PEP 446), so the flag adds nothing (the test checks FD_CLOEXEC on the open descriptor)"
)
_REQUEST = (
    "another size of one read request: a file that does not grow is read to its end "
    "either way, and one that grows still yields more than max_bytes, which is refused"
)
ROOM_EQUIVALENT.update(
    {
        **{
            _GR + f"{fn}__mutmut_{k}": _CLOEXEC
            for fn in ("read_bytes", "file_digest")
            for k in (24, 26, 29, 30, 31, 32)
        },
        **{
            _GR + f"{fn}__mutmut_{k}": _REQUEST
            for fn in ("read_bytes", "file_digest")
            for k in (50, 61, 62, 63, 65)
        },
        _GR + "_reason__mutmut_2": "the OSErrors of os.stat, os.open and os.read always carry "
        "strerror, so the type name is never used",
        _GR + "decode_text__mutmut_6": "codec names are case-insensitive: UTF-8-SIG is utf-8-sig",
        "scanvib.gateway.text.x__escape__mutmut_7": "code 0x100 is not a control character: "
        "_CONTROL never matches it, so < 0x100 and <= 0x100 escape the same characters",
        "scanvib.gateway.text.x__escape__mutmut_8": "code 0x100 is not a control character: "
        "_CONTROL never matches it, so < 0x100 and < 257 escape the same characters",
    }
)

#: Functions that run only while a module is imported (field declarations, rule tables):
#: mutmut switches a mutant on per test, after the import, so no test can see these
#: mutants ("no tests"); counted with the numba-only ones as not reachable by mutmut.
IMPORT_TIME = (_CE + "_keys__", _CE + "_friction__", _CE + "_profile__")
