from stewart_cli.cli.main import main

main()
