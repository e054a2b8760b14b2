from sdax.cli import main

main()
