from rgd.cli import main

main()
