from potatodem.cli import main

main()
