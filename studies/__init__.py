"""Runnable studies (the repository's studies/ folder); installed so that `energyopt validate` finds them."""
