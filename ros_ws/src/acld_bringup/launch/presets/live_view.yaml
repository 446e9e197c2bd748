# Realtime H-infinity loop with the Foxglove live view on ws://127.0.0.1:8765.
clock: realtime
controller: hinf
foxglove: 8765
