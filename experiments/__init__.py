"""experiments of spcoae-torch."""
