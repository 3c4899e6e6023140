"""Control: the NMPC transcription, QIH terminal ingredients, the SQP/RTI solvers, the condensed dense QP, the controller system and its config."""

from ..exports import lazy_exports

# The names a user imports from this subpackage (docs/api).
__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        "TerminalCertificate": "certificate",
        "certify": "certificate",
        "recheck": "certificate",
        "Falsification": "certificate",
        "falsify": "certificate",
        "CertificateUnavailable": "certificate",
    },
)
