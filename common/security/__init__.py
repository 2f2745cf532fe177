"""Key material (PKI), the envelopes that sign every message, and the security policy (TLS,
access control).
"""
