"""The web viewer: an HTTP + WebSocket gateway and its page.

The gateway is in :mod:`prehension.clients.web.gateway`, its pure core in
:mod:`prehension.clients.web.state`, the page in ``index.html``, ``viewer.js``,
``viewer.css``; ``prehension view web`` (cli/commands/view.py) runs it. ``--keys DIR``
makes the gateway's SUB socket a CURVE client of the server; it does not secure the
HTTP side (plain HTTP, so a non-loopback ``--http`` still needs ``--insecure``).
See docs/web_viewer.md.
"""
