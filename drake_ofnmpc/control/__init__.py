"""Control: the NMPC transcription, QIH terminal ingredients, the SQP/RTI solvers, the condensed dense QP, the controller system and its config."""
