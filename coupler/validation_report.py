"""Human-readable form of a validation result (the JSON form is ``to_dict``)."""

from __future__ import annotations


def format_result(result) -> str:
    """One block per case: measured, reference, relative error, tolerance, verdict."""
    verdict = "PASS" if result.passed else "FAIL"
    lines = [
        f"[{verdict}] {result.case}",
        f"    measured   {result.measured:.6g}",
        f"    reference  {result.reference:.6g}",
        f"    rel_error  {result.rel_error:.3e}   (tolerance {result.tolerance:.3e})",
    ]
    for key, value in result.parameters.items():
        lines.append(f"    {key:<10} {value}")
    return "\n".join(lines)
