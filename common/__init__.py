"""The math and the contracts of rendezvous: importable and testable without Zenoh."""
