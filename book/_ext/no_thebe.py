"""Sphinx extension: leave sphinx-thebe's scripts out of the built pages.

Jupyter Book loads sphinx-thebe whether or not live code is offered, and its configuration script
lands twice on pages with code cells (``const THEBE_JS_URL`` declared twice: a console error on
every such page); it also points at a script on a CDN, which an offline book cannot load. This
book offers no live code (no launch buttons), so the scripts are dropped from every page.
"""

from __future__ import annotations


def _drop_thebe(app, pagename, templatename, context, doctree) -> None:  # noqa: ARG001
    scripts = context.get("script_files")
    if not scripts:
        return
    kept = []
    for script in scripts:
        name = str(script)
        body = getattr(script, "attributes", {}).get("body", "")
        if "thebe" in name.lower() or "THEBE_JS_URL" in body:
            continue
        kept.append(script)
    context["script_files"] = kept


def setup(app):
    app.connect("html-page-context", _drop_thebe, priority=900)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
