"""``fetch``: the real Fetch over rosbridge (roslibpy) and its suction valve over CAN."""
