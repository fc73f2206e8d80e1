"""Where an installed ltl-coord package keeps its data: `<prefix>/share/<package>` of the ament index."""

from __future__ import annotations

from pathlib import Path


class PackageDataMissing(LookupError):
    """The package is not in the ament index (the workspace is not built or not on the path)."""


def package_share(package: str) -> Path:
    """The share directory of `package`, found through the ament index (`AMENT_PREFIX_PATH`)."""
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        return Path(get_package_share_directory(package))
    except PackageNotFoundError as exc:
        raise PackageDataMissing(
            f"package {package!r} is not in the ament index; build the workspace (scripts/setup) "
            "and source scripts/env.sh"
        ) from exc
