from fieldbus_gateway.main import main

main()
