"""The teleoperation console: the ``teleop`` command, its HTTP/websocket server and page.

Layer: above ``live`` and ``viz`` (the page's scene is playback's), beside ``cli``.
"""
