"""The wire contract, version 1: pure encode/decode of ZeroMQ multipart messages (no sockets)."""
