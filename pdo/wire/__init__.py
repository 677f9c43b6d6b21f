"""Messages and their transport: versioned schemas, the msgpack codec and frame, the bus and Zenoh,
the key space, the wiring of the roles, identities and the ACL, and each worker process's frame."""
