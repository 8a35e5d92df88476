"""Input adapters (BVH replay, OSC, serial) that feed joint frames to the live engine.

Installed as ``mocap_stream.adapters``. Empty until the live-engine issue: adapters will decode
bytes with pure functions and hand frames to the ring buffer through thin asyncio layers.
"""
