"""ROS domain ids: which ones DDS can use.

A composed recorded run is invisible to other processes unless a domain is asked for
(:func:`sdc_guidance.app.composed_run.run_environment`); this checks the one asked for.
"""
from __future__ import annotations

from sdc_guidance.errors import DomainError, ForeignPublisherError  # noqa: F401 (re-exported)

__all__ = ['DomainError', 'ForeignPublisherError', 'MAX_DOMAIN_ID', 'check_domain_id']

#: The largest domain id with valid ports (7400 + 250 d + 11 <= 65535).
MAX_DOMAIN_ID = 232


def check_domain_id(domain_id: int) -> int:
    """``domain_id`` if DDS can use it (0-232), else :class:`DomainError`.

    With the default port mapping, domain d listens on ports from 7400 + 250 d; above 232
    they pass 65535, and Fast DDS ends the process without an error message.
    """
    if not 0 <= int(domain_id) <= MAX_DOMAIN_ID:
        raise DomainError(f'ROS domain {domain_id} has no valid ports: use 0-{MAX_DOMAIN_ID} '
                          '(0-101 avoids the ephemeral ports on Linux)')
    return int(domain_id)
