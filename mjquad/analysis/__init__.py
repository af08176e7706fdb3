"""Linear analysis: closed-loop poles and stability margins of the controllers (mjquad.analysis.linear)."""
