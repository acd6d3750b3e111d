"""Values a notebook computes for another page of the book to show (myst-nb's glue).

myst-nb pastes across pages only plain text, HTML and images, so what is glued here carries an
HTML rendering beside its plain text. A page shows it with ``{glue} key`` and the option
``:doc: <path of the notebook>`` (a block), or inline with ``{glue}`<path>::key```.
"""

from __future__ import annotations


def glue_markdown(key: str, text: str) -> None:
    """Glue ``text`` (Markdown) under ``key`` for another page of the book to show.

    myst-nb pastes across pages only plain text, HTML and images, so the text is glued as the
    HTML that markdown-it renders from it (and as itself, for plain-text readers). Another page
    shows it with ``{glue} key`` and the option ``:doc: <path of this notebook>``.
    """
    from markdown_it import MarkdownIt
    from myst_nb import glue

    html = MarkdownIt("commonmark").enable("table").render(text)

    class Rendered:
        def _repr_html_(self) -> str:
            return html

        def __repr__(self) -> str:
            return text

    glue(key, Rendered(), display=False)


def glue_text(key: str, text: str) -> None:
    """Glue a short text (a number, a phrase) under ``key`` for another page's running prose:
    ``{glue}`<path of this notebook>::key```. Glued as an HTML span (and as itself), which
    myst-nb pastes inline across pages as plain text rather than as code."""
    from html import escape

    from myst_nb import glue

    class Rendered:
        def _repr_html_(self) -> str:
            return f"<span>{escape(text)}</span>"

        def __repr__(self) -> str:
            return text

    glue(key, Rendered(), display=False)
