"""stc_mj.nlp."""
