"""The design page in the browser (``scanvib ui``): move a gain, see the rig respond.

A Panel app on its Bokeh server, local only (127.0.0.1). The room is split by
concept: :mod:`~scanvib.ui.state` (the rig, the user's choices and the
configuration they make), :mod:`~scanvib.ui.live` (every number and curve of the
page, computed only through scanvib's public API), :mod:`~scanvib.ui.actions`
(the buttons' files and tables), :mod:`~scanvib.ui.views` (the Bokeh figures),
:mod:`~scanvib.ui.app` (layout, callbacks, background runs),
:mod:`~scanvib.ui.pool` (the worker processes, replaced when one dies) and
:mod:`~scanvib.ui.server` (serving). Panel is an optional dependency
(``pip install scanvib[ui]``); only ``views``, ``app`` and ``server`` import it.
"""

__all__: list[str] = []
