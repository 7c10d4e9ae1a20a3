"""What ``test_html_report.py`` and ``test_web.py`` share: a skip, with the reason, where no
Chromium is installed (``scripts/ensure_chromium.sh`` installs one)."""

from __future__ import annotations

import pytest

from ucsnet_deploy.web.headless import find_chromium


def require_chromium(what: str) -> None:
    if find_chromium() is None:
        pytest.skip(f"no Chromium installed (scripts/ensure_chromium.sh installs it, or set UCSNET_CHROMIUM): "
                    f"{what} is not checked in a browser")
