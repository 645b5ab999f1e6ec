"""The peers the Fetch path is tested against: a rosbridge-v2 server with a simulated Fetch
behind it, and a simulated suction valve on CAN (``python -m staxbt.fetch peer``)."""
