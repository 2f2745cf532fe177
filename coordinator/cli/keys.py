"""``rendezvous keys DIR``: the key material of a secure deployment."""

from __future__ import annotations

from pathlib import Path

from common.core.errors import ConfigError

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser(
        "keys",
        help="create a CA, one certificate per process and the pair secrets (for --keys DIR)",
        description="Create (or extend) a keys folder: a certificate authority (ca.pem, "
        "ca.key — keep ca.key offline), the router's and a read-only viewer's identities, and "
        "for every --pair P the identities P/coordinator, P/arm, P/base (certificate common "
        "names coordinator.P, arm.P, base.P) and P/pair.key, the secret that signs every "
        "message of the pair. Private keys are written with mode 0600. Give the folder (or "
        "the part of it a machine needs) to every process with --keys DIR.",
    )
    p.add_argument("dir", type=Path, metavar="DIR", help="the keys folder")
    p.add_argument(
        "--pair",
        dest="pairs",
        action="append",
        default=[],
        metavar="ID",
        help="a pair to make identities for (repeatable; default pair0)",
    )
    p.add_argument(
        "--host",
        dest="hosts",
        action="append",
        default=[],
        metavar="NAME",
        help="a host name or address the certificates name (repeatable; default localhost and "
        "127.0.0.1; the processes do not check names, they check identities)",
    )
    p.add_argument(
        "--rotate",
        action="store_true",
        help="revoke and replace: a new CA, every identity of the folder issued anew under it "
        "and a new secret for each --pair (the other pairs keep theirs); the old certificates "
        "no longer connect once the router and the processes have the new files. Without it "
        "an existing pair is refused",
    )
    p.set_defaults(func=run)


def run(args) -> int:
    from common.security.pki import make_keys

    if args.dir.exists() and not args.dir.is_dir():
        raise ConfigError(f"{args.dir}: exists and is not a folder")
    try:
        written = make_keys(
            args.dir,
            args.pairs or ["pair0"],
            args.hosts or ["localhost", "127.0.0.1"],
            rotate=args.rotate,
        )
    except OSError as exc:
        raise ConfigError(f"cannot write {args.dir}: {exc.strerror}") from None
    for path in written:
        print(path)
    if args.rotate:
        print(
            "a new CA: every certificate of before is revoked — give every process (the router "
            "first) the new ca.pem and its new identity, and restart it"
        )
    print(f"{len(written)} files in {args.dir}; give it to every process with --keys {args.dir}")
    return 0
