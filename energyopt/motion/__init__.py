"""The commanded motion: drive-controlled positioning, CSP setpoint streams, path moves, sequences of a cell."""
