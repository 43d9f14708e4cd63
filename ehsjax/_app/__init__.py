"""Floor 5, the application: the command line, figures, text tables, the Section 5
run and file output. Only this floor parses arguments, prints or draws; the public
`ehsjax.app` and `ehsjax.plot` re-export what a script needs from it."""
