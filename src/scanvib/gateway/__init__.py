"""The gateways every command passes: the one way in for files, and text that stays text.

:mod:`scanvib.gateway.reading` is the one reader of input files (configs,
scenarios, manifests, logs, surfaces, uploads); :mod:`scanvib.gateway.text`
escapes user text for messages and reports. The room sits under every other
room but :mod:`scanvib.errors`, and imports nothing but the standard library.
"""

__all__: list[str] = []
