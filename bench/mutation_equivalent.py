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

# Room suite (issue 23), ``make mutation ROOM=suite``.
_SU = "scanvib.suite.x_"
_NO_COVER = (
    "unreachable (pragma: no cover): every rule of apply and with_values raises ConfigError or "
    "ParameterError, which the branch before catches"
)
ROOM_EQUIVALENT.update(
    {
        _SU + "read_scenario__mutmut_18": "read_toml's default max_bytes is MAX_TOML_BYTES = "
        "1 MiB = MAX_CONFIG_BYTES",
        **{
            _SU + f"read_scenarios__mutmut_{k}": "the default rank is never used: every shipped "
            "file is named in SHIPPED_ORDER (a test checks the folder holds exactly those seven)"
            for k in (11, 13)
        },
        **{_SU + f"build_scenario__mutmut_{k}": _NO_COVER for k in (57, 58, 59, 60, 61)},
    }
)

# Room io (issue 23), ``make mutation ROOM=io``.
_IF = "scanvib.io.files."
_PARENT = (
    "str(path.parent) is never empty (pathlib gives '.' for a bare name), so the "
    "Path('.') branch is never taken"
)
ROOM_EQUIVALENT.update(
    {
        **{_IF + f"xǁOutputsǁfolder__mutmut_{k}": _PARENT for k in (58, 59, 60, 61)},
        **{_IF + f"x__name_fits__mutmut_{k}": _PARENT for k in (3, 4, 5, 6)},
        **{
            _IF + f"x__fsync_dir__mutmut_{k}": "O_DIRECTORY only refuses a path that is not a "
            "folder, and this one always is one: opened read-only with or without it alike "
            "(O_RDONLY is 0; Linux has O_DIRECTORY, so getattr's default is unused)"
            for k in (7, 8, 10, 13, 14, 15, 16)
        },
        **{
            _IF + f"x_write_json__mutmut_{k}": "json_safe has already replaced every non-finite "
            "float by None, so allow_nan never sees one"
            for k in (8, 11, 14)
        },
        **{
            f"scanvib.io.scope.x_discard_created__mutmut_{k}": "paths sorted in reverse order also "
            "put every folder after its sub-folders (a path sorts after its prefix), as the depth "
            "order does; rmdir removes only empty folders"
            for k in (11, 14)
        },
        "scanvib.io.stale.x_alive__mutmut_1": "pid < 0 for pid <= 0: alive(0) then signals this "
        "process's own group with signal 0, which exists: True either way",
        "scanvib.io.stale.x_alive__mutmut_2": "pid <= 1 for pid <= 0: process 1 always exists "
        "(kill(1, 0) succeeds or is refused with EPERM): True either way",
        "scanvib.io.progress.x_progress_bar__mutmut_6": "file stays None: tqdm writes to "
        "sys.stderr for file=None, and wants_progress looks at sys.stderr for stream=None",
        "scanvib.io.progress.xǁStepsǁbegin__mutmut_7": "refresh=True is set_postfix_str's default",
        "scanvib.io.tables.x_read_text__mutmut_77": "codec names are case-insensitive: "
        "UTF-8-SIG is utf-8-sig",
        "scanvib.io.tables.x_read_rows__mutmut_54": "starts[0] is the header's line, which is "
        "dropped (lines = starts[1:])",
        "scanvib.io.tables.x_read_table__mutmut_211": "parse_number took the cell, so once blanks "
        "are stripped it is a plain number with no other white space at its ends",
    }
)
#: mutmut 3 cannot see the umask read at import (``_UMASK = _read_umask()``).
IMPORT_TIME += (_IF + "x__read_umask__",)

_FG = "scanvib.io.figures.x_"
_GRID = "grid(None, **kw) and grid(**kw) turn the grid on, as grid(True, **kw) does"
_BEST = "loc='best' is the default place of Axes.legend"
_SQUEEZE = "squeeze=None is falsy: the axes stay a 2-D array, as with squeeze=False"
_ZIP = "zip(strict=...) over sequences of one length (the axes are made from the panels)"
_NCOLS = "subplots(n) is subplots(n, 1): one column by default"
_CASE = "matplotlib colour names are case-insensitive"
_EMPTY = "an empty legend proxy: plot([]) and fill([]) draw the same nothing as with ([], [])"
_SIGN = "the scale holds both signs (lo <= -1e-9 < 0 < 1e-9 <= hi), so the test is always true"
ROOM_EQUIVALENT.update(
    {
        **{_FG + f"{fn}__mutmut_{k}": _GRID for fn, ks in (
            ("line_plot", (28, 30)), ("stacked_plot", (44, 46)), ("panel_plot", (77, 79)),
            ("histogram_plot", (101, 103))) for k in ks},
        **{_FG + f"{fn}__mutmut_{k}": _BEST for fn, ks in (
            ("line_plot", (34,)), ("heat_map", (177, 180)), ("panel_plot", (83, 85)),
            ("histogram_plot", (107, 109))) for k in ks},
        **{_FG + f"{fn}__mutmut_7": _SQUEEZE for fn in ("stacked_plot", "panel_plot",
                                                        "histogram_plot")},
        **{_FG + f"{fn}__mutmut_{k}": _ZIP for fn, ks in (
            ("stacked_plot", (26, 29, 31)), ("panel_plot", (26, 29, 31, 45, 48)),
            ("histogram_plot", (22, 25, 27, 70, 73))) for k in ks},
        _FG + "stacked_plot__mutmut_9": _NCOLS,
        _FG + "panel_plot__mutmut_10": _NCOLS,
        _FG + "bode_plot__mutmut_8": _NCOLS,
        _FG + "bode_plot__mutmut_101": _CASE,
        _FG + "bode_plot__mutmut_128": _CASE,
        _FG + "bode_plot__mutmut_152": "which= is matched case-insensitively: 'BOTH' is 'both'",
        _FG + "bode_plot__mutmut_144": _GRID,
        _FG + "bode_plot__mutmut_147": _GRID,
        _FG + "bode_plot__mutmut_154": _BEST,
        _FG + "bode_plot__mutmut_156": _BEST,
        **{_FG + f"save__mutmut_{k}": "png is matplotlib's default savefig.format, and the "
           "format name is matched case-insensitively" for k in (7, 10, 13)},
        **{_FG + f"{fn}__mutmut_{k}": _CASE for fn, ks in (
            ("histogram_plot", (44,)), ("heat_map", (91, 127, 162)), ("panel_plot", (50, 55)))
           for k in ks},
        **{_FG + f"heat_map__mutmut_{k}": _EMPTY for k in (138, 139, 155, 156)},
        **{_FG + f"heat_map__mutmut_{k}": _SIGN for k in (75, 93, 94)},
        **{_FG + f"heat_map__mutmut_{k}": "shading 'auto' (the default) is 'nearest' when x and "
           "y have z's shape, as here; pcolormesh lowers the name" for k in (42, 48, 52)},
        **{_FG + f"heat_map__mutmut_{k}": "the colour bar takes its room from the current axes, "
           "which is ax" for k in (64, 67)},
        **{_FG + f"histogram_plot__mutmut_{k}": "the first colour of the default cycle is "
           "tab:blue, and each panel is a fresh axes" for k in (37, 41)},
        **{_FG + f"histogram_plot__mutmut_{k}": "dtype=float dropped: isfinite and hist treat "
           "an integer array as its float copy" for k in (30, 32)},
        _FG + "histogram_plot__mutmut_66": "marked = None is falsy, as False",
    }
)  # fmt: skip

# Room export (issue 23), ``make mutation ROOM=export``.
_XE = "scanvib.export.selfcheck.x_emulate__mutmut_"
_XB = "scanvib.export.selfcheck.x__compiled_check__mutmut_"
_ASCII = (
    "the texts written are ASCII (templates/*.in hold no byte above 0x7f; numbers, version and "
    "id are ASCII), which every encoding Python can pick writes alike (UTF-8 is utf-8)"
)
_XT = "scanvib.export.templates.x_"
_GOOD3 = "good = m[:4]: good[3] is never read (the step reads good[0..2] only)"
_LIMIT = (
    "a limit applied at equality: u is then equal to the limit, so the value is the same "
    "(a zero's sign aside, which no comparison or |difference| sees)"
)
_SIGN = "the sign test of an infinity: value is +inf or -inf, never 0 or 1"
_COMMENT = "the text of a C comment (/* ... */): the program compiled and every output are the same"
#: render_c's comment arguments of the tables (and the error definition, shown in a comment).
_COMMENTS = (11, 22, 23, 24, 28, 35, 36, 37, 44, 51, 52, 53, 57, 64, 65, 66, 70, 77, 78, 82)
_COMMENTS += (89, 90, 91, 219)
ROOM_EQUIVALENT.update(
    {
        _XE + "42": "good starts with 4 entries: it is replaced by a list of 3 at the first "
        "sample (or the first healthy step) before it is read, and only good[0..2] are read",
        _XE + "44": "raw starts with 3 entries: only raw[0] and raw[1] are read or written",
        _XE + "50": "ok starts at 1: the bad sample that raises a fault resets ok to 0, and ok "
        "is read only while a fault is on",
        _XE + "73": "row[1:6] for row[1:5]: the fifth value (the vector's u column) is never "
        "read; the step reads m[0..3] by index",
        _XE + "74": "is_bad = None for False: without the monitor it stays as false as False, "
        "with it the next line sets it",
        _XE + "85": "good also takes the command at the first sample (range(4)): good[3] is "
        "never read, and the first healthy step replaces good by m[:3]",
        _XE + "93": "m[:4] adds the command to the finiteness test, whose finiteness the line "
        "before has already made a fault",
        _XE + "102": "fin(m[1]) for fin(m[0]): a non-finite m[0] or m[1] has already set "
        "is_bad on the line before, which short-circuits this test",
        **{
            _XB + f"{k}": "the name prefix of a temporary folder removed before the function "
            "returns"
            for k in (1, 2, 3)
        },
        **{_XB + f"{k}": _ASCII for k in (7, 9, 12)},
        **{_XE + f"{k}": _GOOD3 for k in (156,)},
        _XE + "163": "mc from good when not faulted: a step that is not faulted is a healthy "
        "one, which has just set good = m[:3] (without the monitor every step is healthy)",
        **{_XE + f"{k}": _LIMIT for k in (204, 208, 214, 220)},
        **{_XT + f"literal__mutmut_{k}": _SIGN for k in (14, 15)},
        _XT + "literal__mutmut_33": "'X' never occurs in a %g number (inf and NaN are handled "
        "before), so any of 'XX.eXX' in text is any of '.e' in text",
        **{
            _XT + f"_table__mutmut_{k}": "dtype=float dropped: every table is a float64 array "
            "of the design already"
            for k in (3, 5)
        },
        **{_XT + f"render_c__mutmut_{k}": _COMMENT for k in _COMMENTS},
        **{
            _XT + f"render_c__mutmut_{k}": "the header template has no $bt_mt field: "
            "Template.substitute ignores the extra keyword"
            for k in (111, 116)
        },
        **{
            _XT + f"render_c__mutmut_{k}": "single=None for the literal False: None is as "
            "false (a double literal either way)"
            for k in (27, 123, 130)
        },
    }
)
