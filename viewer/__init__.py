"""The browser scatter viewer and the websocket server that feeds it live points.

Installed as ``mocap_stream.viewer``. Empty until the viewer issue.
"""
