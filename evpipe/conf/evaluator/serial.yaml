# Simulate in this process, `chunk_size` designs per evpipe.simulate call (bounds peak memory).
kind: serial
chunk_size: 256
