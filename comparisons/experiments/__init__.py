"""The paper's experiments (Sec. V), one module each."""
