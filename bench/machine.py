# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""What every benchmark reports of the machine it ran on."""

from datetime import date
import os
import platform


def cpu_model() -> str:
    """Return the CPU's model name, as /proc/cpuinfo gives it."""
    try:
        with open('/proc/cpuinfo') as info:
            for line in info:
                if line.startswith('model name'):
                    return line.split(':', 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or 'unknown'


def machine() -> dict:
    """Return the date, CPU model, core count and load average of this run."""
    return {'date': date.today().isoformat(), 'machine': cpu_model(), 'cores': os.cpu_count(),
            'load_average_1min': round(os.getloadavg()[0], 2)}
