# The inference runtime (mt::mel, mt::runtime) arrives with issue 5; see DESIGN.md.
